from tland.cli import main

raise SystemExit(main())
