"""``python -m fmus OUT_DIR [NAME ...]``: build the project's FMUs into OUT_DIR."""

from .build import main

raise SystemExit(main())
