"""File formats: motion files, noise caches, arrays, atomic writes and output checks."""
