# Evaluation (filled in by the evaluation stages).
{}
