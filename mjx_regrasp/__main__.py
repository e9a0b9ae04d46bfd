"""`python -m mjx_regrasp ARGS` is `mjx-regrasp ARGS`."""

import sys

from mjx_regrasp.study.cli import main

sys.exit(main())
