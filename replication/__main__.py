import sys

from replication.tools.cli import main

sys.exit(main())
