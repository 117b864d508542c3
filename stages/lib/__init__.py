"""What several stages share and no stage owns: text (tokenizer), text metrics, the training loop
and checkpoints, mixed precision, layers, graph code (graphlib). Nothing here imports a stage."""
