"""The dataset QA report: export checks, statistics against Matterport3D/R2R, the models' metrics."""
