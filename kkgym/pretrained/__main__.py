import sys

from kkgym.pretrained import main

sys.exit(main())
