"""The paper's landing experiments for an exported policy: trials, metrics, report, plots, video."""
