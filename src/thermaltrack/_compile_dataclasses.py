"""``python -m thermaltrack._compile_dataclasses``: write the compiled code of every
module's dataclass methods into ``__pycache__`` (``_dataclass_code.py``; what
``compileall`` is for the ``.pyc`` files)."""
from __future__ import annotations

import sys

from . import _dataclass_code


def main() -> int:
    if not _dataclass_code.installed():
        print("thermaltrack dataclass code: not used on this Python (its dataclasses differs, or "
              "THERMALTRACK_NO_DATACLASS_CACHE is set); nothing written")
        return 0
    files, n, skipped = _dataclass_code.build()
    print(f"thermaltrack dataclass code: {n} generated methods of {len(files)} modules written")
    for s in skipped:
        print(f"  skipped {s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
