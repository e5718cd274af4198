// The compiled core of the Python package: the two indexes over float32 numpy arrays, their batch
// calls with the GIL released, and the file readers. Shapes, dtypes and scipy's conventions are
// handled in python/trailbvh/__init__.py; this layer takes contiguous float32 (N, 3) arrays.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "trailbvh/error.hpp"
#include "trailbvh/io/mesh_io.hpp"
#include "trailbvh/io/point_io.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/parallel.hpp"
#include "trailbvh/point_bvh.hpp"

namespace nb = nanobind;
namespace tb = trailbvh;

namespace {

template <class T, long... Shape>
using In = nb::ndarray<const T, nb::numpy, nb::shape<Shape...>, nb::c_contig, nb::device::cpu>;
using Points = nb::ndarray<const float, nb::numpy, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;

// A new numpy array of `n` elements of T with the given shape, owning its memory.
template <class T>
struct Out {
  T* data;
  nb::capsule owner;
  explicit Out(std::size_t n)
      : data(new T[n > 0 ? n : 1]), owner(data, [](void* p) noexcept { delete[] static_cast<T*>(p); }) {}
  template <std::size_t D>
  nb::ndarray<nb::numpy, T> array(const std::size_t (&shape)[D]) {
    return nb::ndarray<nb::numpy, T>(data, D, shape, owner);
  }
};

std::span<const tb::Vec3> as_points(const Points& a) {
  static_assert(sizeof(tb::Vec3) == 3 * sizeof(float));
  return {reinterpret_cast<const tb::Vec3*>(a.data()), a.shape(0)};
}

// What a query reports: "seconds", the wall time of the library's own batch call (the part a C++
// caller of the same batch would time: no conversions, no Python), and the traversal counters
// when they were asked for.
nb::dict report(const tb::TraversalStats& s, double seconds, bool counters) {
  nb::dict d;
  d["seconds"] = seconds;
  if (!counters) return d;
  d["queries"] = s.queries;
  d["nodes_visited"] = s.nodes_visited;
  d["box_tests"] = s.box_tests;
  d["leaves_visited"] = s.leaves_visited;
  d["prim_tests"] = s.prim_tests;
  d["restarts"] = s.restarts;
  d["stack_pushes"] = s.stack_pushes;
  d["stack_pops"] = s.stack_pops;
  d["max_stack_depth"] = s.max_stack_depth;
  return d;
}

// Wall seconds of f().
template <class F>
double timed(F&& f) {
  const auto t0 = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The run options every query takes: traversal by name, worker threads (0: every core), queries
// in flight per thread (0: automatic), counters into `stats` when asked for.
template <class Options>
Options run_options(const std::string& traversal, int threads, int interleave, tb::TraversalStats* stats) {
  Options o;
  o.traversal = tb::parse_traversal(traversal);
  o.threads = threads;
  o.interleave = interleave;
  o.stats = stats;
  return o;
}

tb::BuildOptions build_options(tb::BuildOptions b, int arity, int leaf_size, int threads, bool quantize,
                               const std::string& wide_collapse, bool points) {
  b.arity = arity;
  b.quantize = quantize;
  if (wide_collapse == "sah")
    b.wide_collapse = tb::WideCollapse::sah;
  else if (wide_collapse == "greedy")
    b.wide_collapse = tb::WideCollapse::greedy;
  else
    throw tb::InvalidInput("wide_collapse must be 'sah' or 'greedy' (got '" + wide_collapse + "')");
  if (leaf_size > 0) {
    b.max_leaf_size = leaf_size;
    // Points: the SAH never splits a node that fits a leaf (full leaves, PointBvh's default).
    if (points) b.traversal_cost = static_cast<float>(leaf_size);
  } else if (leaf_size < 0) {
    throw tb::InvalidInput("leaf_size must be >= 1 (got " + std::to_string(leaf_size) + ")");
  }
  b.threads = threads;
  return b;
}

class PointIndex {
 public:
  PointIndex(const Points& points, int arity, int leaf_size, int threads, bool quantize,
             const std::string& wide_collapse) {
    const std::span<const tb::Vec3> p = as_points(points);
    const tb::BuildOptions b =
        build_options(tb::PointBvh::default_build_options(), arity, leaf_size, threads, quantize, wide_collapse, true);
    nb::gil_scoped_release release;
    index_ = std::make_unique<tb::PointBvh>(p, b);
  }

  [[nodiscard]] std::size_t size() const { return index_->size(); }
  [[nodiscard]] int arity() const { return index_->arity(); }
  [[nodiscard]] bool quantized() const { return index_->trees().quantized(); }
  [[nodiscard]] std::size_t memory_bytes() const { return index_->memory_bytes(); }

  // (d2 (Q, k) float32, index (Q, k) int64, stats or None): a Q x k table, missing = (inf, n).
  nb::tuple knn(const Points& queries, std::size_t k, float max_radius, const std::string& traversal, int threads,
                int interleave, bool want_stats) const {
    const std::span<const tb::Vec3> q = as_points(queries);
    tb::TraversalStats stats;
    auto o = run_options<tb::KnnOptions>(traversal, threads, interleave, want_stats ? &stats : nullptr);
    o.max_radius = max_radius;
    if (k == 0) throw tb::InvalidInput("k must be >= 1 (got 0)");
    if (q.size() > std::numeric_limits<std::size_t>::max() / k) throw tb::InvalidInput("queries x k overflows");
    Out<float> d2(q.size() * k);
    Out<std::int64_t> idx(q.size() * k);
    double seconds = 0;
    {
      nb::gil_scoped_release release;
      std::vector<tb::Neighbor> table(q.size() * k);
      seconds = timed([&] { index_->knn_batch(q, k, table, o); });
      tb::parallel_for(q.size(), threads, [&](std::size_t b, std::size_t e, int) {
        for (std::size_t i = b * k; i < e * k; ++i) {
          d2.data[i] = table[i].distance_squared;
          idx.data[i] = table[i].index;
        }
      });
    }
    const std::size_t shape[2] = {q.size(), k};
    return nb::make_tuple(d2.array(shape), idx.array(shape), report(stats, seconds, want_stats));
  }

  // (offsets (Q + 1) int64, index (M) int64, stats or None): compressed rows
  // sorted by distance then index. r is one radius, or one per query (r_each).
  nb::tuple radius(const Points& queries, float r, const In<float, -1>& r_each, bool per_query,
                   const std::string& traversal, int threads, int interleave, bool want_stats) const {
    tb::TraversalStats stats;
    double seconds = 0;
    const tb::NeighborLists lists =
        search(queries, r, r_each, per_query, traversal, threads, interleave, want_stats ? &stats : nullptr, seconds);
    Out<std::int64_t> offsets(lists.offsets.size());
    Out<std::int64_t> idx(lists.neighbors.size());
    for (std::size_t i = 0; i < lists.offsets.size(); ++i)
      offsets.data[i] = static_cast<std::int64_t>(lists.offsets[i]);
    for (std::size_t i = 0; i < lists.neighbors.size(); ++i) idx.data[i] = lists.neighbors[i].index;
    const std::size_t so[1] = {lists.offsets.size()}, sn[1] = {lists.neighbors.size()};
    return nb::make_tuple(offsets.array(so), idx.array(sn), report(stats, seconds, want_stats));
  }

  // scipy's output: row q of the answer as a Python list of ints stored into out[q], `out` being a
  // numpy object array of Q elements. Rows are sorted by index (sort_by_index, on the workers
  // with the GIL released) or left in distance order. Returns the stats dict or None.
  nb::object radius_lists(const Points& queries, float r, const In<float, -1>& r_each, bool per_query,
                          const std::string& traversal, int threads, int interleave, bool want_stats,
                          bool sort_by_index, nb::object out) const {
    tb::TraversalStats stats;
    double seconds = 0;
    tb::NeighborLists lists =
        search(queries, r, r_each, per_query, traversal, threads, interleave, want_stats ? &stats : nullptr, seconds);
    const std::size_t nq = lists.offsets.size() - 1;
    if (nb::len(out) != nq)
      throw tb::InvalidInput("radius_lists: out has " + std::to_string(nb::len(out)) + " elements for " +
                             std::to_string(nq) + " queries");
    if (sort_by_index) {
      nb::gil_scoped_release release;
      tb::parallel_for(nq, threads, [&](std::size_t b, std::size_t e, int) {
        for (std::size_t q = b; q < e; ++q)
          std::sort(lists.neighbors.begin() + static_cast<std::ptrdiff_t>(lists.offsets[q]),
                    lists.neighbors.begin() + static_cast<std::ptrdiff_t>(lists.offsets[q + 1]),
                    [](const tb::Neighbor& a, const tb::Neighbor& c) { return a.index < c.index; });
      });
    }
    for (std::size_t q = 0; q < nq; ++q) {
      const std::size_t b = lists.offsets[q], n = lists.offsets[q + 1] - b;
      PyObject* row = PyList_New(static_cast<Py_ssize_t>(n));
      if (row == nullptr) throw nb::python_error();
      for (std::size_t j = 0; j < n; ++j) {
        PyObject* v = PyLong_FromUnsignedLong(lists.neighbors[b + j].index);
        if (v == nullptr) {
          Py_DECREF(row);
          throw nb::python_error();
        }
        PyList_SET_ITEM(row, static_cast<Py_ssize_t>(j), v);
      }
      // SetItem takes its own reference to the row; ours is dropped.
      const int rc = PySequence_SetItem(out.ptr(), static_cast<Py_ssize_t>(q), row);
      Py_DECREF(row);
      if (rc != 0) throw nb::python_error();
    }
    return report(stats, seconds, want_stats);
  }

 private:
  // The radius search itself, with the GIL released: one radius for all queries (a batch) or one
  // a query (r_each, single queries on the workers).
  tb::NeighborLists search(const Points& queries, float r, const In<float, -1>& r_each, bool per_query,
                           const std::string& traversal, int threads, int interleave, tb::TraversalStats* want,
                           double& seconds) const {
    const std::span<const tb::Vec3> q = as_points(queries);
    const auto o = run_options<tb::RadiusOptions>(traversal, threads, interleave, want);
    if (per_query && r_each.shape(0) != q.size())
      throw tb::InvalidInput("r has " + std::to_string(r_each.shape(0)) + " radii for " + std::to_string(q.size()) +
                             " query points");
    tb::NeighborLists lists;
    nb::gil_scoped_release release;
    if (!per_query) {
      seconds = timed([&] { index_->radius_batch(q, r, lists, o); });
      return lists;
    }
    std::vector<std::vector<tb::Neighbor>> each(q.size());
    const float* radii = r_each.data();
    for (std::size_t i = 0; i < q.size(); ++i)
      if (!(radii[i] >= 0.0f))
        throw tb::InvalidInput("radius search: r must be >= 0 (query " + std::to_string(i) + ")");
    std::vector<tb::TraversalStats> per(static_cast<std::size_t>(tb::resolve_threads(threads)));
    seconds = timed([&] {
      tb::parallel_for(q.size(), threads, [&](std::size_t b, std::size_t e, int worker) {
        tb::RadiusOptions one = o;
        one.stats = want != nullptr ? &per[static_cast<std::size_t>(worker)] : nullptr;
        for (std::size_t i = b; i < e; ++i) index_->radius(q[i], radii[i], each[i], one);
      });
    });
    if (want != nullptr)
      for (const auto& s : per) *want += s;
    lists.offsets.assign(1, 0);
    for (const auto& l : each) {
      lists.neighbors.insert(lists.neighbors.end(), l.begin(), l.end());
      lists.offsets.push_back(lists.neighbors.size());
    }
    return lists;
  }

  std::unique_ptr<tb::PointBvh> index_;
};

class MeshIndex {
 public:
  MeshIndex(const Points& vertices, const In<std::int64_t, -1, 3>& faces, int arity, int leaf_size, int threads,
            bool quantize, float spatial_splits, const std::string& wide_collapse) {
    tb::TriangleMesh mesh;
    const std::span<const tb::Vec3> v = as_points(vertices);
    mesh.vertices.assign(v.begin(), v.end());
    const std::int64_t* f = faces.data();
    mesh.triangles.resize(faces.shape(0));
    for (std::size_t t = 0; t < faces.shape(0); ++t)
      for (std::size_t c = 0; c < 3; ++c) {
        const std::int64_t x = f[t * 3 + c];
        if (x < 0 || static_cast<std::uint64_t>(x) >= mesh.vertices.size())
          throw tb::InvalidInput("face " + std::to_string(t) + " refers to vertex " + std::to_string(x) +
                                 " but there are " + std::to_string(mesh.vertices.size()) + " vertices");
        mesh.triangles[t][c] = static_cast<std::uint32_t>(x);
      }
    tb::BuildOptions b =
        build_options(tb::MeshBvh::default_build_options(), arity, leaf_size, threads, quantize, wide_collapse, false);
    b.spatial_splits = spatial_splits;
    nb::gil_scoped_release release;
    index_ = std::make_unique<tb::MeshBvh>(mesh, b);
  }

  [[nodiscard]] std::size_t size() const { return index_->size(); }
  [[nodiscard]] int arity() const { return index_->arity(); }
  [[nodiscard]] bool quantized() const { return index_->trees().quantized(); }
  [[nodiscard]] std::size_t memory_bytes() const { return index_->memory_bytes(); }

  // (points (Q, 3) float32, d2 (Q) float64, face (Q) int64, uv (Q, 2) float32, stats or None).
  nb::tuple closest_point(const Points& queries, double max_distance, const std::string& traversal, int threads,
                          int interleave, bool want_stats) const {
    const std::span<const tb::Vec3> q = as_points(queries);
    tb::TraversalStats stats;
    auto o = run_options<tb::ClosestPointOptions>(traversal, threads, interleave, want_stats ? &stats : nullptr);
    o.max_distance = max_distance;
    Out<float> pts(q.size() * 3), uv(q.size() * 2);
    Out<double> d2(q.size());
    Out<std::int64_t> face(q.size());
    double seconds = 0;
    {
      nb::gil_scoped_release release;
      std::vector<tb::ClosestPoint> out(q.size());
      seconds = timed([&] { index_->closest_point_batch(q, out, o); });
      tb::parallel_for(q.size(), threads, [&](std::size_t b, std::size_t e, int) {
        for (std::size_t i = b; i < e; ++i) {
          for (int c = 0; c < 3; ++c)
            pts.data[i * 3 + static_cast<std::size_t>(c)] =
                out[i] ? out[i].point[c] : std::numeric_limits<float>::quiet_NaN();
          d2.data[i] = out[i] ? out[i].distance_squared : std::numeric_limits<double>::infinity();
          face.data[i] = out[i].prim;
          uv.data[i * 2] = out[i].u;
          uv.data[i * 2 + 1] = out[i].v;
        }
      });
    }
    const std::size_t s3[2] = {q.size(), 3}, s1[1] = {q.size()}, s2[2] = {q.size(), 2};
    return nb::make_tuple(pts.array(s3), d2.array(s1), face.array(s1), uv.array(s2),
                          report(stats, seconds, want_stats));
  }

  // (t (Q) float32, face (Q) int64, u (Q), v (Q), stats or None); a miss is t = inf, face = -1.
  nb::tuple intersect(const Points& origins, const Points& directions, const In<float, -1>& tmax,
                      const std::string& traversal, int threads, int interleave, bool want_stats) const {
    tb::TraversalStats stats;
    const auto o = run_options<tb::RayOptions>(traversal, threads, interleave, want_stats ? &stats : nullptr);
    const std::size_t n = origins.shape(0);
    Out<float> t(n), u(n), v(n);
    Out<std::int64_t> face(n);
    double seconds = 0;
    {
      nb::gil_scoped_release release;
      const std::vector<tb::Ray> rays = make_rays(origins, directions, tmax, threads);
      std::vector<tb::Hit> hits(rays.size());
      seconds = timed([&] { index_->intersect_batch(rays, hits, o); });
      tb::parallel_for(n, threads, [&](std::size_t b, std::size_t e, int) {
        for (std::size_t i = b; i < e; ++i) {
          const bool hit = static_cast<bool>(hits[i]);
          t.data[i] = hit ? hits[i].t : std::numeric_limits<float>::infinity();
          face.data[i] = hits[i].prim;
          u.data[i] = hit ? hits[i].u : 0.0f;
          v.data[i] = hit ? hits[i].v : 0.0f;
        }
      });
    }
    const std::size_t s[1] = {n};
    return nb::make_tuple(t.array(s), face.array(s), u.array(s), v.array(s), report(stats, seconds, want_stats));
  }

  // (blocked (Q) bool, stats or None).
  nb::tuple occluded(const Points& origins, const Points& directions, const In<float, -1>& tmax,
                     const std::string& traversal, int threads, int interleave, bool want_stats) const {
    tb::TraversalStats stats;
    const auto o = run_options<tb::RayOptions>(traversal, threads, interleave, want_stats ? &stats : nullptr);
    const std::size_t n = origins.shape(0);
    Out<bool> blocked(n);
    double seconds = 0;
    {
      nb::gil_scoped_release release;
      const std::vector<tb::Ray> rays = make_rays(origins, directions, tmax, threads);
      std::vector<std::uint8_t> out(rays.size());
      seconds = timed([&] { index_->occluded_batch(rays, out, o); });
      for (std::size_t i = 0; i < n; ++i) blocked.data[i] = out[i] != 0;
    }
    const std::size_t s[1] = {n};
    return nb::make_tuple(blocked.array(s), report(stats, seconds, want_stats));
  }

 private:
  // The rays, built and checked on the workers (with the GIL released by the caller); the first
  // bad ray's error names its index.
  static std::vector<tb::Ray> make_rays(const Points& origins, const Points& directions, const In<float, -1>& tmax,
                                        int threads) {
    const std::size_t n = origins.shape(0);
    if (directions.shape(0) != n || tmax.shape(0) != n)
      throw tb::InvalidInput("origins, directions and tmax must have the same length (got " + std::to_string(n) + ", " +
                             std::to_string(directions.shape(0)) + ", " + std::to_string(tmax.shape(0)) + ")");
    const auto o = as_points(origins), d = as_points(directions);
    const float* t1 = tmax.data();
    std::vector<tb::Ray> rays(n, tb::Ray(tb::Vec3::Zero(), tb::Vec3::UnitX()));
    std::vector<std::pair<std::size_t, std::string>> bad(static_cast<std::size_t>(tb::resolve_threads(threads)),
                                                         {n, std::string()});
    tb::parallel_for(n, threads, [&](std::size_t b, std::size_t e, int worker) {
      for (std::size_t i = b; i < e; ++i) {
        try {
          rays[i] = tb::Ray(o[i], d[i], 0.0f, t1[i]);
        } catch (const tb::InvalidInput& err) {
          bad[static_cast<std::size_t>(worker)] = {i, err.what()};
          return;
        }
      }
    });
    const auto first =
        std::min_element(bad.begin(), bad.end(), [](const auto& a, const auto& c) { return a.first < c.first; });
    if (first->first < n) throw tb::InvalidInput("ray " + std::to_string(first->first) + ": " + first->second);
    return rays;
  }

  std::unique_ptr<tb::MeshBvh> index_;
};

nb::tuple load_mesh(const std::string& path) {
  tb::TriangleMesh m;
  {
    nb::gil_scoped_release release;
    m = tb::io::load_mesh(path);
  }
  Out<float> v(m.vertices.size() * 3);
  Out<std::int64_t> f(m.triangles.size() * 3);
  for (std::size_t i = 0; i < m.vertices.size(); ++i)
    for (int c = 0; c < 3; ++c) v.data[i * 3 + static_cast<std::size_t>(c)] = m.vertices[i][c];
  for (std::size_t i = 0; i < m.triangles.size(); ++i)
    for (std::size_t c = 0; c < 3; ++c) f.data[i * 3 + c] = m.triangles[i][c];
  const std::size_t sv[2] = {m.vertices.size(), 3}, sf[2] = {m.triangles.size(), 3};
  return nb::make_tuple(v.array(sv), f.array(sf));
}

nb::ndarray<nb::numpy, float> load_points(const std::string& path, bool drop_non_finite) {
  std::vector<tb::Vec3> p;
  {
    nb::gil_scoped_release release;
    tb::io::PointLoadOptions o;
    o.drop_non_finite = drop_non_finite;
    p = tb::io::load_points(path, o);
  }
  Out<float> out(p.size() * 3);
  for (std::size_t i = 0; i < p.size(); ++i)
    for (int c = 0; c < 3; ++c) out.data[i * 3 + static_cast<std::size_t>(c)] = p[i][c];
  const std::size_t s[2] = {p.size(), 3};
  return out.array(s);
}

}  // namespace

NB_MODULE(_trailbvh, m) {
  m.doc() = "trailbvh's compiled core; use the trailbvh package.";
  nb::register_exception_translator([](const std::exception_ptr& p, void*) {
    try {
      std::rethrow_exception(p);
    } catch (const tb::IoError& e) {
      PyErr_SetString(PyExc_OSError, e.what());
    } catch (const tb::InvalidInput& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
  m.attr("max_interleave") = tb::kMaxInterleave;
  nb::class_<PointIndex>(m, "PointIndex")
      .def(nb::init<const Points&, int, int, int, bool, const std::string&>(), nb::arg("points"), nb::arg("arity"),
           nb::arg("leaf_size"), nb::arg("threads"), nb::arg("quantize"), nb::arg("wide_collapse") = "sah")
      .def_prop_ro("size", &PointIndex::size)
      .def_prop_ro("arity", &PointIndex::arity)
      .def_prop_ro("quantized", &PointIndex::quantized)
      .def_prop_ro("memory_bytes", &PointIndex::memory_bytes)
      .def("knn", &PointIndex::knn)
      .def("radius", &PointIndex::radius)
      .def("radius_lists", &PointIndex::radius_lists);
  nb::class_<MeshIndex>(m, "MeshIndex")
      .def(nb::init<const Points&, const In<std::int64_t, -1, 3>&, int, int, int, bool, float, const std::string&>(),
           nb::arg("vertices"), nb::arg("faces"), nb::arg("arity"), nb::arg("leaf_size"), nb::arg("threads"),
           nb::arg("quantize"), nb::arg("spatial_splits"), nb::arg("wide_collapse") = "sah")
      .def_prop_ro("size", &MeshIndex::size)
      .def_prop_ro("arity", &MeshIndex::arity)
      .def_prop_ro("quantized", &MeshIndex::quantized)
      .def_prop_ro("memory_bytes", &MeshIndex::memory_bytes)
      .def("closest_point", &MeshIndex::closest_point)
      .def("intersect", &MeshIndex::intersect)
      .def("occluded", &MeshIndex::occluded);
  m.def("load_mesh", &load_mesh, nb::arg("path"));
  m.def("load_points", &load_points, nb::arg("path"), nb::arg("drop_non_finite"));
}
