# regolith::engine (in progress)
