"""Evaluation: the recognition evaluator (an ST-GCN over both persons), the paper's
metrics (FID, accuracy, diversity, multimodality, APE/AVE), interaction success rates,
non-learned references, and the protocol runner. Imports torch."""
