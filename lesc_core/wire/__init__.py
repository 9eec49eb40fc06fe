"""What crosses a process boundary: the messages and their byte encodings, the one transport interface with its
in-memory implementation, and the weight bundles."""
