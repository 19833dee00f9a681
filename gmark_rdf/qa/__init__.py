"""V2V-GoT-QA text: number, point and trajectory formatting and the answer templates."""
