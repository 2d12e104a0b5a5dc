"""``python -m diesel_ros``: the same as the ``diesel-ros`` command."""

from diesel_ros.cli import main

raise SystemExit(main())
