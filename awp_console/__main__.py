from awp_console.cli import main

raise SystemExit(main())
