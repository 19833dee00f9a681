"""V2V-GoT-QA text: number, point and trajectory formatting, answer templates, questions and
tolerant parsers (``gmark_rdf.qa.text``)."""
