"""Desktop (host) code shared by `hal_sim` and `trainer`, numpy only, importing
neither: `recording` (the recording format on disk), `tabular` (CSV/TSV and
per-gesture folders -> recordings), `checks` (command-line argument checks
both tools use), `files` (writing files atomically with the user's umask), `protocol` (the link
protocol in one name space, with the desktop's parsers).

Layering, one way: device <- host <- hal_sim <- trainer.
"""
