"""``python -m fmus OUT_DIR [NAME ...]``: build the project's FMUs into OUT_DIR."""

from .build_fmus import main

raise SystemExit(main())
