"""``python -m hapticlab.cli ARGS`` is ``hapticlab ARGS``."""

from ..process_exit import exit_now
from .app import main

exit_now(main())
