#pragma once
/// Placing a new map on the Earth while mapping it: the GPS fixes paired with the trajectory
/// (pipeline::GeoFit), or with the back end the graph's estimate of its keyframes, stored in the
/// map's index as they improve.
#include <memory>

#include <spdlog/logger.h>

#include "pceslam/daemon/map_service.hpp"
#include "pceslam/drivers/sweep.hpp"
#include "pceslam/pipeline/backend.hpp"
#include "pceslam/pipeline/geo.hpp"
#include "pceslam/pipeline/odometry.hpp"

namespace pceslam::daemon {

class MapGeoreference {
 public:
  /// `backend`: the back end when there is one (it must outlive this), else null.
  MapGeoreference(MapService& map, const pipeline::Backend* backend, spdlog::logger& log);

  void add_fix(const drivers::GpsFix& fix);
  /// A sweep's result: a registered pose joins the fit (a dead-reckoned one says nothing of
  /// where the map is). A track that restarted ends the fit: the poses after it are offset from
  /// those before, so the map is placed a last time by the fixes before it.
  void add_sweep(const pipeline::SweepResult& r);
  /// The map placed a last time (the back end stopped: its graph as it stands).
  void finish() { place(true); }

 private:
  /// From 20 fixes paired with the trajectory, then every 30 more, and at the end (`last`), the
  /// fit is solved again and stored, until its baseline is 2 km (then the odometry's drift, not
  /// the fixes, would limit it).
  void place(bool last);

  MapService& map_;
  const pipeline::Backend* backend_;
  spdlog::logger& log_;
  std::unique_ptr<pipeline::GeoFit> fit_ = std::make_unique<pipeline::GeoFit>();
  std::size_t fitted_pairs_ = 0;  ///< in the fit stored last
  std::size_t next_at_ = 20;      ///< pairs at which to solve next
  bool disagrees_ = false;        ///< a fit was refused for its residual (warned once)
};

}  // namespace pceslam::daemon
