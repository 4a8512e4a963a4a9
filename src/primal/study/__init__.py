"""Perceptual studies (docs/study.md): blind side-by-side video pairs, the static study page, and BPR.

- :mod:`primal.study.sets`: a study set from pairs of motions (seeded, balanced left/right order,
  a manifest the page loads that names no method, the key in a separate file);
- :mod:`primal.study.motions`: the pairs' motions from the evaluation protocols (Tab. 1 / Tab. 2);
- :mod:`primal.study.scoring`: answer files checked against the manifest, joined with the key, BPR
  per baseline with a 95 % Wilson interval;
- ``page/``: the study page (HTML + JS + CSS, no network), copied into every set.
"""
from primal.study.scoring import AnswersError, score_answers, wilson_interval
from primal.study.sets import PAGE_VERSION, StudyPair, assign_sides, build_study_set

__all__ = ["AnswersError", "PAGE_VERSION", "StudyPair", "assign_sides", "build_study_set", "score_answers",
           "wilson_interval"]
