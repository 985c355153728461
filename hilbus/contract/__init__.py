"""The bus contract as code: the SI signal types, the message names the code uses, the mapping between the
two and the DBC's signals, and the Protocols a plant model and a controller offer. Imports nothing else of
ours, so the in-process bench and every node can build on it."""
