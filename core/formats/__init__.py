"""File plumbing: crash-safe writes (atomic replace, JSON Lines journals), bounded reads of the files a user
gives (text, JSON, YAML, TOML; one-line errors naming the file), graspstudio's candidate files and grasps.xml
(with its XSD schema), and the config file loader.

Above the vocabulary and config, below `geometry`: it knows the nouns it writes, never how they are made.
Other systems' formats are `core.interop`; a run folder's files are owned by `core.run.folder`.
"""
