"""The base layer every wing uses: the model protocol, the archive, results, checks."""
