site_name: hybridkit
site_description: Switched kinematic constraint systems after Tanaka & Matsuno, for any robot whose wheels or feet come and go.
docs_dir: docs
site_dir: site
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts (eqs. (1)-(14)): architecture.md
  - Tutorial: tutorial.md
  - Modelling a robot: modelling.md
  - Planning the head's motion: planning.md
  - Examples:
      - Wheeled snake: snake.md
      - Wheel-legged rover: rover.md
  - Command line: cli.md
  - ROS 2: ros.md
  - Logs in Foxglove: logs.md
  - Results: results.md
  - Performance: performance.md
  - Safety: safety.md
  - Model export: model-export.md
  - API reference:
      - api/index.md
      - The model: api/model.md
      - Control: api/control.md
      - Costs and guards: api/costs-guards.md
      - Prediction and scheduling: api/prediction.md
      - Running: api/running.md
      - Records: api/records.md
      - ROS 2: api/ros.md
      - Foundation: api/foundation.md
      - Snake: api/snake.md
      - Rover: api/rover.md
  - Changelog: changelog.md
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
hooks:
  - tools/docs_hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [".", "examples/snake", "examples/rover"]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            show_submodules: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            heading_level: 2
            merge_init_into_class: true
            docstring_section_style: table
            signature_crossrefs: true
            filters: ["!^_"]
            scoped_crossrefs: true
            relative_crossrefs: true
markdown_extensions:
  - admonition
  - pymdownx.arithmatex:
      generic: true
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
