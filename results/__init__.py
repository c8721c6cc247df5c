"""What a run records (topics, schemas, MCAP writer and reader), loaders, figures and tables."""
