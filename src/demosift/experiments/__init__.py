"""The papers' experiments: each a function returning a results object, plus report writers."""
