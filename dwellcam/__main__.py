import sys

from dwellcam.cli import main

sys.exit(main())
