"""``stewart-lm campaign run`` and ``campaign reduce``: a test campaign flown through the node graph, and reduced."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    campaign = sub.add_parser("campaign", help="a test campaign: a grid of forced oscillations, flown and reduced",
                              description="A campaign file (config/campaigns/*.yaml) is a grid of forced "
                                          "oscillations: axis x incidence x amplitude x frequency x repeats, each "
                                          "point flown wind on and with its wind-off tare.")
    actions = campaign.add_subparsers(dest="action", required=True, metavar="ACTION")
    run = actions.add_parser("run", help="fly every point of a campaign (resumable)",
                             description="Flies every flight of the campaign through the node graph (stewart-lm run "
                                         "in a process of its own, each on its own ROS domain), up to --jobs at a "
                                         "time; a line per flight, an index of what was flown (DIR/index.json). Run "
                                         "again, a flight already recorded and complete is not flown again. Ctrl-C "
                                         "brings the running flights home and ends (exit code 130).")
    run.add_argument("campaign", help="a campaign file, or a shipped name (e.g. pitch_incidence_sweep)")
    run.add_argument("--out", required=True, help="the campaign's folder")
    run.add_argument("--jobs", type=int, default=1, help="flights at a time (default 1; the graph takes a core)")
    run.add_argument("--domains", help="ROS domain ids for the jobs, comma-separated (default: the ones after "
                                       "ROS_DOMAIN_ID)")
    run.add_argument("--shard", default="1/1", metavar="K/N",
                     help="fly only the K-th of every N flights (default 1/1: all): N machines, one folder")
    run.set_defaults(func=cmd_run)
    red = actions.add_parser("reduce", help="reduce every point of a flown campaign into one table and plots",
                             description="Reduces every point with its tare (as stewart-lm derivatives) in parallel; "
                                         "writes derivatives.csv/.parquet (a row per point and frequency, with "
                                         "standard errors and the aero file's values), separated.csv/.parquet (Cm_q "
                                         "and Cm_alpha_dot apart from pitch and plunge points) and plots against "
                                         "reduced frequency and incidence; prints the throughput.")
    red.add_argument("folder", help="the campaign's folder (campaign run --out)")
    red.add_argument("--jobs", type=int, default=1, help="local worker processes (default 1)")
    red.add_argument("--dask", metavar="ADDRESS",
                     help="reduce on a Dask cluster instead: its scheduler's address (tcp://host:8786), or 'local' "
                          "for a local cluster of --jobs worker processes")
    red.set_defaults(func=cmd_reduce)


def cmd_run(args: argparse.Namespace) -> int:
    from ..campaign import load_campaign
    from ..campaign_flights import fly_campaign

    if args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs}: allowed 1 or more")
    domains = [int(d) for d in args.domains.split(",")] if args.domains else None
    k, _, n = args.shard.partition("/")
    if not (k.isdigit() and n.isdigit() and 1 <= int(k) <= int(n)):
        raise ValueError(f"--shard {args.shard}: allowed K/N with 1 <= K <= N, e.g. 2/4")
    return fly_campaign(load_campaign(args.campaign), args.out, args.jobs, domains,
                        say=lambda line: print(line, flush=True), shard=(int(k), int(n)))


def cmd_reduce(args: argparse.Namespace) -> int:
    from ..campaign_reduce import reduce_campaign

    if args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs}: allowed 1 or more")
    if not args.dask:
        result = reduce_campaign(args.folder, args.jobs, say=lambda line: print(line, flush=True))
    else:
        from distributed import Client, LocalCluster

        local = args.dask == "local"
        cluster = LocalCluster(n_workers=args.jobs, threads_per_worker=1, processes=True) if local else None
        with Client(cluster or args.dask) as client:
            result = reduce_campaign(args.folder, executor=client.get_executor(),
                                     say=lambda line: print(line, flush=True))
        if cluster is not None:
            cluster.close()
    print("\n".join(f"  {path}" for path in result["files"]))
    return 0 if all(row.get("in_phase") is not None and not row["flags"] for row in result["rows"]) else 1
