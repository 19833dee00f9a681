"""V2V-GoT-QA compatibility: records, generator, evaluator, official asset layout.

Library entry points (see each module's docstring):

    gmark_rdf.bench.kit        load_kit_frames(path) -> list[dict]; parse_kit_frame(d) -> KitFrame
                               compute_kit_source(frames) -> KitSource (real / simulated)
    gmark_rdf.bench.generate   generate_questions(frames, *, rules) -> list[QARecord]
                               generate_question_set(...) -> QuestionSet (records + frame counts)
                               chain_context(record, parent_texts) -> QARecord
                               future_boxes_from_kit(frames, records)
    gmark_rdf.bench.frame_state compute_frame_state(window, rules): the official arithmetic
    gmark_rdf.bench.compare    compare_records(generated, reference) -> Comparison
    gmark_rdf.bench.make       make_benchmark(kit, out, ...) -> manifest
    gmark_rdf.bench.evaluate   evaluate(questions, answers, *, kit_frames=None) -> Report
                               answers_from_outputs(questions, outputs); format_report_table(r)
    gmark_rdf.bench.records    QARecord, AnswerRecord, load/save_questions, load/save_answers
    gmark_rdf.bench.assets     load_v2vgot_assets(root), save_v2vgot_assets(frames, root),
                               to_scene_dict(frame)
    gmark_rdf.bench.geometry   pose arithmetic; gmark_rdf.bench.metrics: pure numpy metrics
    gmark_rdf.bench.plan_copy  run_plan_copy(bench_dir) -> MethodRun (NQ8/NQ9: the stated plan)
    gmark_rdf.bench.latency    measure_bench_latency(bench_dir, cfg) -> LatencyReport
    gmark_rdf.bench.report     build_report(ReportSpec) -> ReportData (gmark report);
                               report_page.write_report(data, out_dir): report.md/.json, *.png
    gmark_rdf.qa.rules         OFFICIAL, CORRECTED, get_rules(name)  (differences: RULES.md)
    gmark_rdf.qa.geometry      notable objects and occluders (the label definitions)
    gmark_rdf.qa.text          format_* / answer_nq1..9 / question_text / parse_*
"""
