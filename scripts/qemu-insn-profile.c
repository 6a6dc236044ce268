/* QEMU 7.2 TCG plugin (API v1): an instruction profile of chosen tick windows. Counts the
 * executed instructions of every translation block while a window is open (from the start
 * marker to any of the stop markers, as scripts/qemu-insn-modes.c), for the windows whose
 * index (1-based, over all windows) is in [from, to] (default: every window), and prints
 * "pc insns" per block start address at exit; scripts/m4f-profile.sh maps them to functions.
 *   -plugin ./libinsnprofile.so,start=0xADDR,stop0=0xADDR,...,from=N,to=N */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stddef.h>
#define EXPORT __attribute__((visibility("default")))
typedef uint64_t qemu_plugin_id_t;
struct qemu_plugin_tb;
extern void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t, void (*)(qemu_plugin_id_t, struct qemu_plugin_tb *));
extern size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *);
extern uint64_t qemu_plugin_tb_vaddr(const struct qemu_plugin_tb *);
extern void qemu_plugin_register_vcpu_tb_exec_cb(struct qemu_plugin_tb *, void (*)(unsigned int, void *), int flags, void *);
extern void qemu_plugin_register_atexit_cb(qemu_plugin_id_t, void (*)(qemu_plugin_id_t, void *), void *);
extern void qemu_plugin_outs(const char *);
EXPORT int qemu_plugin_version = 1;
#define NSTOP 8
#define NTB 65536
static uint64_t start_addr, stop_addr[NSTOP], from = 1, to = UINT64_MAX, window;
static int open_window;
struct tb { uint64_t pc, n, count; };
static struct tb tbs[NTB];
static size_t ntb;
static void on_start(unsigned int vcpu, void *u) { window++; open_window = window >= from && window <= to; }
static void on_stop(unsigned int vcpu, void *u) { open_window = 0; }
static void on_exec(unsigned int vcpu, void *u) { if (open_window) { struct tb *t = u; t->count += t->n; } }
static void tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb) {
    uint64_t pc = qemu_plugin_tb_vaddr(tb);
    if (pc == start_addr) qemu_plugin_register_vcpu_tb_exec_cb(tb, on_start, 0, NULL);
    for (int k = 0; k < NSTOP; k++)
        if (stop_addr[k] && pc == stop_addr[k]) qemu_plugin_register_vcpu_tb_exec_cb(tb, on_stop, 0, NULL);
    if (ntb < NTB) {
        struct tb *t = &tbs[ntb++];
        t->pc = pc; t->n = qemu_plugin_tb_n_insns(tb); t->count = 0;
        qemu_plugin_register_vcpu_tb_exec_cb(tb, on_exec, 0, t);
    }
}
static void at_exit(qemu_plugin_id_t id, void *p) {
    char b[96];
    for (size_t i = 0; i < ntb; i++) {
        if (!tbs[i].count) continue;
        snprintf(b, sizeof b, "prof 0x%llx %llu\n", (unsigned long long)tbs[i].pc, (unsigned long long)tbs[i].count);
        qemu_plugin_outs(b);
    }
}
EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const void *info, int argc, char **argv) {
    for (int i = 0; i < argc; i++) {
        if (!strncmp(argv[i], "start=", 6)) start_addr = strtoull(argv[i] + 6, NULL, 0);
        if (!strncmp(argv[i], "from=", 5)) from = strtoull(argv[i] + 5, NULL, 0);
        if (!strncmp(argv[i], "to=", 3)) to = strtoull(argv[i] + 3, NULL, 0);
        if (!strncmp(argv[i], "stop", 4) && argv[i][4] >= '0' && argv[i][4] < '0' + NSTOP && argv[i][5] == '=')
            stop_addr[argv[i][4] - '0'] = strtoull(argv[i] + 6, NULL, 0);
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, tb_trans);
    qemu_plugin_register_atexit_cb(id, at_exit, NULL);
    return 0;
}
