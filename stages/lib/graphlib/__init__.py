"""The project's graph code (no networkx): navigation graphs and their betweenness centrality."""
from stages.lib.graphlib.betweenness import betweenness_centrality
from stages.lib.graphlib.graph import RTOL, Graph, NoPathError, dataset_graph, read_graph

__all__ = ["RTOL", "Graph", "NoPathError", "betweenness_centrality", "dataset_graph", "read_graph"]
