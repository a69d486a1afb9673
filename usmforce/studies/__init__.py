"""Named collections of runs built on the batch machinery: the paper's suites and the robustness suite."""
