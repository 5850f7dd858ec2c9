"""``python -m fourdp …`` is ``studyctl …`` (where the console script is not on PATH)."""

from fourdp.cli import main

main()
