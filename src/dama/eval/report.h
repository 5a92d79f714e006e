#pragma once
// A self-contained HTML report of one reconstruction (images embedded as data URIs): ground
// truth beside the reconstruction for a few test views, each layer alone, label masks, the
// metric table and the stage timings.
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "dama/eval/evaluate.h"

namespace dama::eval {

struct ReportView {
  std::string name;
  std::filesystem::path truth_rgb, truth_mask, rgb, labels;           // PNG files
  std::vector<std::pair<std::string, std::filesystem::path>> layers;  // (layer name, PNG)
};

struct ReportContent {
  std::string title;
  std::string subject;  // one-line description of the data
  std::vector<ReportView> views;
  EvalResult metrics;
  std::map<std::string, double> stage_seconds;
};

// Writes `path` atomically. Label PNGs are drawn in the label colours.
void write_report(const std::filesystem::path& path, const ReportContent& content);

}  // namespace dama::eval
