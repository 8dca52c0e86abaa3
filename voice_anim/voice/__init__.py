"""Voice: the command grammars, the offline recognizers and their audio sources.

``grammar`` parses text into command dicts (one JSON grammar per language, ``grammars/``);
``speech`` is the recognizers' public entry (``make_recognizer``, ``recognize_file``,
``Listener``...), built from ``segmenter`` (energy segmentation), ``recognizer`` (segmenter +
engine + rejection), ``pocketsphinx_engine`` and ``vosk_engine``, ``fusion`` (the grammar search + Whisper:
``whisper_engine``, ``phonetic``; ``engine_download`` installs it), ``sources`` (WAV files, the
microphone), ``listener`` (the thread that feeds a queue) and ``child`` (the listener in a
child process, ``python -m voice_anim listen``, whose events a reader thread queues, so that
Blender's process never loads a native speech library); ``hangul`` spells Korean in English
phones; ``download`` fetches and safely unpacks speech models. Native engines are
imported only when a recognizer is built.
"""
