"""The export stage: trainer files, USD scenes, Matterport3DSimulator skyboxes, MCAP shards."""
