"""Model export benchmark (issue 14): seconds to export an n-link snake, cold.

Each format runs in a fresh interpreter (sympy keeps caches across calls), building the
declaration, deriving eq. (1) and writing the files with the eq. (9) obstacle term.

Usage: ``python benchmarks/model_export.py [--links 20] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile

EXPORT = """
import sys, time
started = time.perf_counter()
from hybridkit import ExportedFunction
from hybridkit_snake.cost import inverse_distance
from hybridkit_snake.robot import SnakeGeometry, build_model
imported = time.perf_counter()
links, format, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
model = build_model(links, SnakeGeometry())
expression, _, parameters = inverse_distance(links, SnakeGeometry(), model)
model.export(format, out, [ExportedFunction("inverse_distance", expression, parameters)])
print(time.perf_counter() - imported, imported - started)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--links", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    arguments = parser.parse_args()
    report = []
    for format in ("latex", "markdown", "c", "python"):
        with tempfile.TemporaryDirectory() as out:
            done = subprocess.run(
                [sys.executable, "-c", EXPORT, str(arguments.links), format, out],
                capture_output=True,
                text=True,
                check=True,
            )
        export_s, import_s = map(float, done.stdout.split())
        report.append({"format": format, "export_s": export_s, "import_s": import_s})
    if arguments.json:
        print(json.dumps({"links": arguments.links, "export": report}, indent=2))
        return
    for row in report:
        seconds = f"{row['export_s']:.2f} s (+ {row['import_s']:.2f} s imports)"
        print(f"n = {arguments.links} {row['format']}: {seconds}")


if __name__ == "__main__":
    main()
