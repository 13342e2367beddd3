from qsec.cli import main

raise SystemExit(main())
