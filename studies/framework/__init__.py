"""The framework the studies are built on: the common runner (flags, outputs, results document),
scenarios and episodes, executors, the model cache, profiles, records, summaries and pairing, judging
and the dry-run estimator."""
