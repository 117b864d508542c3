"""The world stage: source houses (procedural, or a Matterport3D download), their panoramas,
navigation graphs and seed instructions."""
