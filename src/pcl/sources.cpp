#include "igasa/pcl/fpfh_source.h"
#include "igasa/pcl/igasa_registration.h"
#include "igasa/pipeline/learned_source.hpp"

namespace igasa {

std::vector<std::shared_ptr<const CorrespondenceSource>> make_sources(const RegistrationConfig& cfg) {
  std::vector<std::shared_ptr<const CorrespondenceSource>> s;
  if (cfg.features == FeatureMode::Learned || cfg.features == FeatureMode::Hybrid)
    s = make_learned_sources(cfg);
  if (cfg.features == FeatureMode::Fpfh || cfg.features == FeatureMode::Hybrid)
    s.push_back(std::make_shared<FpfhSource>());
  return s;
}

}  // namespace igasa
