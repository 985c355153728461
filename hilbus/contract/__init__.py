"""The bus contract as types: the SI signal dataclasses and their mapping to the DBC signals."""
