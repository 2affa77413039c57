"""Scenarios and routes (see ../shared/DESIGN.md): Leaderboard 2.0 route files
(`scenarios.route_file`: read / write, towns `"<map>:<seed>"`, the 2 m / 10 deg trigger rule),
the catalogue of the 29 scenario types (`scenarios.catalog.SCENARIO_TYPES`), built-in route sets
generated from seeds (`scenarios.route_sets`: train / val / test / eval) and the
`drivecot-routes` command (`scenarios.cli`). `scenarios` imports `sim`, never `expert`."""
