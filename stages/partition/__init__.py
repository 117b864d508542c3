"""Stage ``partition``: rooms of each house graph by betweenness centrality."""
