"""xrayjoints: finger-joint landmarks and phalanx lengths from hand radiographs.

The small public API; each stage lives in its own module (``io``, ``hand``,
``axes``, ``joints``, ``measure``, ``stats``, ``compare``, ``synth``, ...).
"""

import logging

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["__version__"]
