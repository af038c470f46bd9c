"""Planning the follow-up dive: coverage survey, RRT photo passes, next-best views, the inspection tour, and the
coverage audit of the dive just done (ALGORITHMS.md §3)."""
