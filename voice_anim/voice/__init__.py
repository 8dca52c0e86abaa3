"""Voice: the command grammars, the offline recognizers and their audio sources.

``grammar`` parses text into command dicts (one JSON grammar per language, ``grammars/``);
``speech`` segments audio, runs the grammar-restricted engines (pocketsphinx, vosk) and turns
speech into commands; ``hangul`` spells Korean in English phones; ``download`` fetches and
safely unpacks speech models. Native engines are imported only when a recognizer is built.
"""
