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
  - Examples:
      - Wheeled snake: snake.md
      - Wheel-legged rover: rover.md
  - Command line: cli.md
  - Results: results.md
  - Performance: performance.md
  - Safety: safety.md
  - Model export: model-export.md
  - API reference: api.md
  - Changelog: changelog.md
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
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
