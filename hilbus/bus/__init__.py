"""Bus access: open a python-can bus from a spec, the DBC codec with E2E, receive supervision, logs, load."""
