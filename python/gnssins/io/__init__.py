"""File readers and writers. Readers refuse what they cannot read, naming file and line."""
