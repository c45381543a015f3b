"""Test support shared across the suite: ``tests/support`` is importable by module name.

ddp_spawn children unpickle classes of the support modules, so they must be importable by name
(spawn passes sys.path on).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent / "support"))
