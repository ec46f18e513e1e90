"""Mutants of issue 39's choke points, each applied alone: does the test written for it kill it?

    python docs/tools/hostile_mutants.py

Each mutant undoes one guard the way a plausible edit would; each names the tests that hold it.
"""

from __future__ import annotations

from mutate import main

ISO, ST, CACHE = "tests/test_isolation.py", "tests/test_statuses.py", "tests/test_cache.py"
OUT, INP = "tests/test_hostile_outputs.py", ["tests/test_hostile_inputs.py", "-m", "not physics"]
PASS = "tests/test_hostile_pass.py"
MUTANTS = [
    # untrusted code only in the child, the protocol checked on the class, copies of what the verdict reads
    ("mjtrack/control/protocol.py", "    if not satisfies(cls):\n        raise ConfigError(key, f\"{target} {PROTOCOL}\")\n",
     "", [ISO, "-k", "refused_unconstructed or side_effects"]),
    ("mjtrack/control/protocol.py", "            isolated = probe(ctl[\"target\"], params, model)\n"
                                    "            return isolated, isolated.files\n", "", [ISO, "-k", "never_reaches"]),
    ("mjtrack/sim/runner.py", "    own_model = copy.deepcopy(model) if setup.controller", "    own_model = model if setup.controller",
     [ISO, "-k", "zeroes_its_model"]),
    ("mjtrack/sim/loop.py", "builtin_step(cfg[BUILTIN], P, X, t, ref.copy(), p, R, v, w)",
     "builtin_step(cfg[BUILTIN], P, X, t, ref, p, R, v, w)", [ISO, "-k", "writes_the_reference"]),
    ("mjtrack/control/isolate.py", "    except BaseException as exc:  # SystemExit included",
     "    except Exception as exc:  # SystemExit included", [ISO, "-k", "never_reaches"]),
    ("mjtrack/control/closure.py", "    return None if any(_within(real, r) for r in roots) else real",
     "        return None", [ISO, "-k", "identity"]),
    ("mjtrack/outputs/summary.py", "    if not len(result.log):", "    if False:", [ISO, "-k", "without_a_row"]),
    # the plant, the verdict and the log in the parent; the child sandboxed (F1-F4, F9)
    ("mjtrack/control/isolate.py", "        if fd > 2 and fd not in keep:", "        if False:", [ISO, "-k", "descriptors"]),
    ("mjtrack/control/isolate.py", "        _prctl(PR_SET_DUMPABLE, 0, 0, 0, 0)\n", "", [ISO, "-k", "dumpable"]),
    ("mjtrack/control/isolate.py", "        os.setsid()  # a group of its own", "        pass  # a group of its own",
     [ISO, "-k", "signals_every"]),
    ("mjtrack/control/isolate.py", "                if not _unshare(sealed, cache):", "                if False:",
     [ISO, "-k", "signals_every"]),
    ("mjtrack/control/isolate.py", "        for path in sealed:\n", "        for path in []:\n", [ISO, "-k", "write_nothing"]),
    ("mjtrack/studies/campaign/__init__.py", "            protect(out)  # a sample's", "            pass  # a sample's",
     [ISO, "-k", "write_nothing"]),
    ("mjtrack/control/isolate.py", "    paths |= {os.path.abspath(p or os.curdir) for p in sys.path if isinstance(p, str)}\n", "",
     [ISO, "-k", "write_nothing"]),
    ("mjtrack/control/isolate.py", "    files = set(static_closure(target)) | {f", "    files = set() | {f",
     [ISO, "-k", "hide_its_modules and empty"]),
    ("mjtrack/control/closure.py", "        if not stat.S_ISREG(os.stat(real).st_mode):", "        if False:",
     [ISO, "-k", "hide_its_modules and fifo"]),
    ("mjtrack/control/isolate.py", "        if tag == b\"e\" and isinstance(answer.get(\"failed\"), str):",
     "        if tag == b\"e\" and \"failed\" in answer or \"value\" in answer:", [ISO, "-k", "shape_but_not"]),
    ("mjtrack/control/isolate.py", "    except (ValueError, RecursionError):\n        answer = None",
     "    except ValueError:\n        answer = None", [ISO, "-k", "shape_but_not"]),
    ("mjtrack/control/isolate.py", "        key = c[0] if c[0].startswith(\"controller.\") and c[0].isprintable() else \"controller.target\"",
     "        key = c[0]", [ISO, "-k", "shape_but_not"]),
    ("mjtrack/control/protocol.py", "    return \"\".join(c if c.isprintable() else", "    return \"\".join(c if True else",
     [ISO, "-k", "printable"]),
    ("mjtrack/control/isolate.py", "        if not _lock():\n", "        if False:\n", [ISO, "-k", "neither_unseal"]),
    ("mjtrack/control/isolate.py", "        for path in _mount_points():", "        for path in []:", [ISO, "-k", "neither_unseal"]),
    # each child's temporary directories its own (the fourth pass's earlier results and PATH entry in /tmp)
    ("mjtrack/control/isolate.py", "if libc.mount(b\"tmpfs\", target, b\"tmpfs\", 0, b\"mode=1777\") != 0:",
     "if libc.mount(target, target, None, MS_BIND | MS_REC, None) != 0 or not _remount(libc, path, read_only=False):",
     [ISO, "-k", "outlives"]),
    ("mjtrack/control/isolate.py", "steps = [(p, \"tmpfs\") for p in holes if p not in sealed] + ", "steps = ",
     [ISO, "-k", "outlives"]),
    ("mjtrack/control/isolate.py", "_remount(libc, path, read_only=how == \"ro\")", "_remount(libc, path, read_only=False)",
     [ISO, "-k", "outlives"]),
    ("mjtrack/control/isolate.py", "            steps.append((os.path.realpath(cache), \"rw\"))", "            pass",
     [ISO, "-k", "caches_where"]),
    ("mjtrack/sim/session.py", "fork(self._serve, controllers_cache(identity(self.isolated)))",
     "fork(self._serve, controllers_cache())", [ISO, "-k", "caches_where"]),
    ("mjtrack/control/isolate.py", "sorted(digest.hashes(isolated.files).items())", "sorted(isolated.files)",
     [ISO, "-k", "identity_is"]),
    # the kernel's knobs, the cgroups and /dev read-only to a child run by root (the fifth pass)
    ("mjtrack/control/isolate.py", 'PSEUDO = {"proc", "nsfs", "binfmt_misc", "autofs"}',
     'PSEUDO = {"proc", "nsfs", "binfmt_misc", "autofs", "sysfs", "cgroup", "cgroup2", "devtmpfs"}', [ISO, "-k", "knobs"]),
    ("mjtrack/control/isolate.py", "        for path in KERNEL_KNOBS:\n", "        for path in ():\n", [ISO, "-k", "knobs"]),
    # what a child prints, relayed line by line, printable, marked (the fifth pass)
    ("mjtrack/control/isolate.py", "    os.dup2(output, 1)\n    os.dup2(output, 2)\n", "", [ISO, "-k", "printable_lines"]),
    ("mjtrack/control/isolate.py", "(printable(line.decode(\"utf-8\", \"backslashreplace\"))[:SAID_LIMIT] for line in lines)",
     "(line.decode(\"utf-8\", \"backslashreplace\")[:SAID_LIMIT] for line in lines)", [ISO, "-k", "printable_lines"]),
    ("mjtrack/control/isolate.py", "[:SAID_LIMIT] for line in lines)", " for line in lines)", [ISO, "-k", "printable_lines"]),
    ("mjtrack/control/isolate.py", "out = \"\".join(f\"controller: {t}\\n\"", "out = \"\".join(f\"{t}\\n\"",
     [ISO, "-k", "printable_lines"]),
    # identity: relative imports and the kernel's module (the sixth pass)
    ("mjtrack/control/closure.py", "            files |= _relative(path, node.level, node.module, [a.name for a in node.names])\n",
     "            pass\n", [ISO, "-k", "every_module_a_controller"]),
    ("mjtrack/control/isolate.py", "        step = protocol.kernel(obj, model, ref0)[3] if has_kernel else None",
     "        step = None", [ISO, "-k", "kernel_names"]),
    ("mjtrack/control/protocol.py", "        kernel(controller, model, ref0)  # its compiled step's module", "        pass  # its compiled step's module",
     [ISO, "-k", "kernel_names"]),
    ("mjtrack/outputs/files.py", " and _inside(k)\n", "\n", [OUT, "-k", "force_refuses_anything"]),
    # no local service, no flood past a deadline (the seventh pass)
    ("mjtrack/control/isolate.py", "CLONE_NEWNET | CLONE_NEWIPC) != 0:", "CLONE_NEWNET) != 0:", [ISO, "-k", "no_service"]),
    ("mjtrack/control/isolate.py", "    return _no_unix_sockets()\n", "    return True\n", [ISO, "-k", "no_service"]),
    ("mjtrack/control/isolate.py", "            if not ready or (deadline is not None and time.perf_counter() > deadline):",
     "            if not ready:", [ISO, "-k", "floods"]),
    ("mjtrack/control/isolate.py", "        if self.shown >= SHOWN_LIMIT:", "        if False:", [ISO, "-k", "floods"]),
    ("mjtrack/control/closure.py", "        if isinstance(node, ast.Call) and (name := _imported_by_name(node, aliases)):",
     "        if False:",
     [ISO, "-k", "every_module_a_controller"]),
    ("mjtrack/control/closure.py", "            real = _archive_of(real)\n", "            pass\n", [ISO, "-k", "every_module_a_controller"]),
    # one reader for the JSON files mjtrack reads back (the seventh pass); its S_ISREG check is left out: a FIFO
    # without a writer, opened without blocking, reads as empty, so no test tells it apart
    ("mjtrack/outputs/files.py", "    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | _NOFOLLOW | os.O_NONBLOCK, dir_fd=dir_fd)\n    try:\n        st",
     "    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | _NOFOLLOW, dir_fd=dir_fd)\n    try:\n        st", [OUT, "-k", "never_a_hang"]),
    ("mjtrack/outputs/files.py", "    except RecursionError:\n        raise ValueError(\"it nests", "    except ZeroDivisionError:\n        raise ValueError(\"it nests",
     [OUT, "-k", "never_a_hang"]),
    ("mjtrack/outputs/report.py", "    except (TypeError, AttributeError, KeyError, IndexError, ValueError, RecursionError, UnicodeDecodeError) as exc:",
     "    except (KeyError,) as exc:", [OUT, "-k", "holding_what_mjtrack"]),
    # the filter's other architectures and socketpair (the eighth pass)
    ("mjtrack/control/isolate.py", "        (jeq, 0, 8, audit),", "        (jeq, 0, 7, audit),", [ISO, "-k", "around_the_filter"]),
    ("mjtrack/control/isolate.py", "        (jeq, 0, 2, nr_pair),", "        (jeq, 0, 2, 0xFFFFFFFF),", [ISO, "-k", "around_the_filter"]),
    ("mjtrack/studies/campaign/__init__.py", "provenance.changed(before if isinstance(before, dict) else {}, camp.inputs)",
     "provenance.changed(before, camp.inputs)", [OUT, "-k", "field_of_another_type"]),
    ("mjtrack/studies/campaign/__init__.py", "_seconds(files.read_json(out / META).get(\"wall_time_s\"))",
     "files.read_json(out / META).get(\"wall_time_s\")", [OUT, "-k", "field_of_another_type"]),
    # (os.chdir(os.getcwd()) in _lock is left out: here /tmp is on the root filesystem, whose mount is read-only
    # in the child, so the old working directory is read-only either way; it matters where /tmp is a mount
    # of its own, whose original the child would otherwise still write through)
    ("mjtrack/api.py", "    summary[\"provenance\"] = record\n",
     "    summary[\"provenance\"] = provenance.record(provenance.input_files(setup))\n", [ISO, "-k", "hashes_the_scenario"]),
    ("mjtrack/control/isolate.py", "CLONE_NEWUSER | CLONE_NEWPID | CLONE_NEWNS | CLONE_NEWNET)",
     "CLONE_NEWUSER | CLONE_NEWPID | CLONE_NEWNS)", [ISO, "-k", "reaches_no_server"]),
    ("mjtrack/api.py", "provenance.record(provenance.input_files(setup), setup.input_sha256)",
     "provenance.record(provenance.input_files(setup))", [ISO, "-k", "hashes_the_scenario"]),
    ("mjtrack/inputs/provenance.py", "_GIT_SAFE = [\"-c\", \"core.fsmonitor=false\", \"-c\",", "_GIT_SAFE = [\"-c\",",
     [ISO, "-k", "git_runs_no_hook"]),
    ("mjtrack/inputs/provenance.py", "timeout=10, env={**os.environ, **_GIT_ENV})", "timeout=10, env=None)",
     [ISO, "-k", "git_runs_no_hook"]),
    ("mjtrack/control/isolate.py", "    signal.signal(signal.SIGTERM, signal.SIG_IGN)\n    _reap_strays()\n",
     "    signal.signal(signal.SIGTERM, signal.SIG_IGN)\n", [ISO, "-k", "grandchild_left"]),
    ("mjtrack/control/isolate.py", "        _release_parent()\n", "        _reap_strays()\n        _release_parent()\n",
     [ISO, "-k", "api_user"]),
    ("mjtrack/control/isolate.py", "            if fd is not None:\n                self.poll.register(fd, select.POLLIN)",
     "            if fd == reader:\n                self.poll.register(fd, select.POLLIN)", [ISO, "-k", "on_its_pipe"]),
    ("mjtrack/sim/runner.py", "                    if not np.isfinite(wanted).all():", "                    if False:",
     ["tests/test_controllers.py", "-k", "answer_of_inf"]),
    ("mjtrack/sim/runner.py", "                if code == loop.CONTROL and si[loop.STATUS] != loop.OK:",
     "                if False:", [ISO, "-k", "crash_in_reset"]),
    # one status table
    ("mjtrack/verdict/statuses.py", "    return status in JUDGED\n", "    return status != \"invalid\"\n", [ST]),
    ("mjtrack/studies/margins/levels.py", "if any(judged(status) and r < 0 for r, status in runs):",
     "if any(r < 0 for r, status in runs):", [ST, "-k", "margin_level"]),
    ("mjtrack/studies/falsify/search.py", "    counts = ses.store.counts_of(i for t in trials for i in t.samples)",
     "    counts = dict(ses.store.counts)", [ST, "-k", "counts_are"]),
    ("mjtrack/outputs/summary.py", "    if judged(result.status):\n", "    if True:\n", [ST, "-k", "cut_short"]),
    ("mjtrack/verdict/theorem1.py", "        decided = started and judged(status)\n", "        decided = started\n",
     ["tests/test_theorem1.py", "-k", "cut_short"]),
    # replays
    ("mjtrack/outputs/report.py", "    extra = (\"--plant\", plant) if plant not in (None, \"mujoco\") else ()",
     "    extra = ()", [ST, "-k", "plant_its_search"]),
    ("mjtrack/studies/campaign/spec.py", "    if Path(camp.scenario).suffix != \".toml\" or Path(camp.scenario).is_absolute():",
     "    if True:", [ST, "-k", "replays_from_anywhere"]),
    # the cache
    ("mjtrack/support/_jit.py", "            if f.read() != hashlib.sha256(raw).hexdigest().encode():",
     "            if False:", [CACHE, "-k", "checksum"]),
    ("mjtrack/support/_jit.py", "    caching.IndexDataCacheFile._load_index = index_or_empty\n", "", [CACHE, "-k", "damaged"]),
    ("mjtrack/support/_jit.py", "    why = _unusable(wanted)\n", "    why = None\n", [CACHE, "-k", "unusable"]),
    ("mjtrack/support/_jit.py", "                _regular(self._index_path)  # numba's own open", "                pass  # numba's own open",
     [CACHE, "-k", "not_a_file and fifo and nbi"]),
    ("mjtrack/support/_jit.py", "        raw = _regular(path)\n", "        raw = open(path, \"rb\").read()\n",
     [CACHE, "-k", "not_a_file and fifo and nbc and not sha256"]),
    ("mjtrack/support/_jit.py", "    caching.Cache.save_overload = save_or_skip\n", "", [CACHE, "-k", "not_a_file and directory"]),
    # one writer, the manifest, the lock (tests/test_hostile_outputs.py)
    ("mjtrack/outputs/files.py", "    if not stat.S_ISREG(st.st_mode):\n        _refuse(", "    if False:\n        _refuse(",
     [OUT]),
    ("mjtrack/outputs/files.py", "                return sha256_at(dfd, name) == want", "                return True", [OUT]),
    ("mjtrack/outputs/files.py", "            elif sha256_at(dfd, name) == kind:\n                os.unlink(name, dir_fd=dfd)",
     "            else:\n                os.unlink(name, dir_fd=dfd)", [OUT]),
    ("mjtrack/studies/campaign/__init__.py", "        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)", "        pass",
     [OUT, "-k", "lock"]),
    # every number checked, undecided windows, the log's names (tests/test_hostile_inputs.py)
    ("mjtrack/support/validate.py", "    if not math.isfinite(value):\n        raise ConfigError(key, f\"expected {what}, got {value!r}\")",
     "", INP),
    ("mjtrack/verdict/requirements.py", "        if lo < t[0] - tol or hi > t[-1] + tol:", "        if False:", INP),
    ("mjtrack/verdict/requirements.py", "        if b < 0 or b > e or not math.isfinite(e):", "        if b < 0:", INP),
    ("mjtrack/vehicles/base.py", "        elif n in names[:i]:", "        elif False:", INP),
    # the fresh pass's findings (tests/test_hostile_pass.py)
    ("mjtrack/support/_signals.py", "        exc = exc.__cause__ if exc.__cause__ is not None else None if exc.__suppress_context__ "
                            "else exc.__context__", "        exc = exc.__cause__ or exc.__context__", [PASS, "-k", "trusted or from_none"]),
    ("mjtrack/control/protocol.py", "        return getattr(obj, name, None)\n    except BaseException as exc:",
     "        return getattr(obj, name, None)\n    except ZeroDivisionError as exc:", [PASS, "-k", "getattr"]),
    ("mjtrack/control/protocol.py", "    except BaseException as exc:  # its __float__ or __array__ raising SystemExit",
     "    except (TypeError, ValueError) as exc:  # its __float__ or __array__ raising SystemExit", [PASS, "-k", "trusted"]),
    ("mjtrack/control/closure.py", "            todo += [g for name in _imports(f) if (g := _user_file(locate(name), roots))]\n", "",
     [ISO, "-k", "compute_runs"]),
    ("mjtrack/studies/campaign/worker.py", "    if not len(result.log):  # a controller whose child died", "    if False:  # a controller whose child died",
     [PASS, "-k", "trace_of_a_run_without_a_row"]),
    ("mjtrack/cli.py", "    sys.stdout, sys.stderr = _Guarded(sys.stdout), _Guarded(sys.stderr)\n", "",
     [PASS, "-k", "stream", "tests/test_cli.py::test_a_closed_stdout_or_stderr_does_not_fail_an_ok_run"]),
    ("mjtrack/inputs/scenario.py", "    if control_every > max(n_steps, 1):", "    if False:", [PASS, "-k", "exactly_one_line"]),
    ("mjtrack/verdict/requirements.py", "        with contextlib.redirect_stderr(io.StringIO()):", "        with contextlib.nullcontext():",
     [PASS, "-k", "exactly_one_line"]),
    ("mjtrack/outputs/rundir.py", "        os.rmdir(tempfile.mkdtemp(dir=anc, prefix=\".mjtrack-probe-\"))", "        pass",
     [PASS, "-k", "nothing_can_be_made"]),
    ("mjtrack/studies/campaign/__init__.py", "            workers = whole(\"--workers\", workers, 1, MAX_WORKERS)", "            pass",
     [PASS, "-k", "worker_count"]),
    ("mjtrack/support/specialise.py", "    except (OSError, MjtrackError) as exc:  # damaged or not ours", "    except ZeroDivisionError as exc:  # damaged or not ours",
     [PASS, "-k", "generated_module"]),
    ("mjtrack/envs/tracking.py", "        if start_spread > setup.max_position_error:", "        if False:", [PASS, "-k", "spread"]),
    ("mjtrack/plants/disturbance.py", "        seed = whole(\"disturbance.sensor_noise.seed\", seed, 0)", "        pass",
     [PASS, "-k", "seed"]),
    # the smaller ones
    ("mjtrack/studies/campaign/worker.py", "            except (OSError, MjtrackError) as exc:",
     "            except ZeroDivisionError as exc:", ["tests/test_campaign.py", "-k", "full_disk"]),
    ("mjtrack/envs/tracking.py", "        size = tuple(whole(key, v, 16, MAX_SIDE) for key, v in ((\"width\", width), "
                                 "(\"height\", height)))", "        size = (int(width), int(height))",
     ["tests/test_envs.py", "-k", "frame_size"]),
    ("mjtrack/control/isolate.py", "        gc.freeze()\n", "", [ISO, "-k", "garbage"]),
    # the ninth pass: locate walks sys.path itself, namespace portions included, and the first regular package wins
    ("mjtrack/control/closure.py", "            portions.append(base)\n", "            pass\n", [ISO, "-k", "locate_finds or namespace_package_two"]),
    ("mjtrack/control/closure.py", "            if init is not None:\n                return init, [base]\n", "",
     [ISO, "-k", "locate_finds"]),
]

if __name__ == "__main__":
    raise SystemExit(main(MUTANTS))
