"""Data contracts: typed models for every file the pipeline reads or writes."""
