"""Planning ahead of the one-step law: obstacle motion learned from the past (``motion``), timed
joint-space routes on it (``route``), and the supervisor that hands the arm from the law to a route
when the law's own predicted future is unsafe (``supervisor``)."""
